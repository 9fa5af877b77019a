# capslight real training corpus v1: every image's source (repository, commit, path), sha256 of the source file
# and of the prepared file, and the licence of each source. Rebuild and build: docs/real-corpus.md.
format: capslight-corpus-manifest
version: 1
name: real_v1
about: 'capslight''s real training corpus: public multi-view photo collections (research use, never copied into the repository). Rebuild: docs/real-corpus.md.'
prepare:
  max_side: 1024
  quality: 92
  pillow: 13.0.0
  how: EXIF orientation applied, longer side shrunk to <= max_side (Lanczos), JPEG at quality with the rest of the EXIF kept and orientation set to 1 (capslight.data.corpus.prepare_image)
val_scenes:
- statue
- freiburg
sources:
  alicevision/dataset_buddha:
    url: https://github.com/alicevision/dataset_buddha
    commit: 9067f679eb5a772c3e818b7a12dc35882c071858
    licence: CC BY 4.0 (dataset README)
  alicevision/dataset_monstree:
    url: https://github.com/alicevision/dataset_monstree
    commit: c697b936be47d6b78ce58d7eb4188e6908503ee2
    licence: none stated (repository README says only 'Images dataset for 3D reconstruction'); research use
  mapillary/OpenSfM:
    url: https://github.com/mapillary/OpenSfM
    commit: 238744cdf3b5d50149c50d136a87f7fea25ad5cd
    licence: BSD-2-Clause (repository LICENSE)
  openMVG/ImageDataset_SceauxCastle:
    url: https://github.com/openMVG/ImageDataset_SceauxCastle
    commit: fde7f5faba555e3c54700477c304488613346a19
    licence: Copyright 2012 Pierre Moulon, 'image sample for the openMVG SfM chain' (Readme.txt); research use
  snavely/bundler_sfm:
    url: https://github.com/snavely/bundler_sfm
    commit: a35a8f589b7b8419f43f9e41553a84522faa6f9e
    licence: GPL (repository)
  NVlabs/instant-ngp:
    url: https://github.com/NVlabs/instant-ngp
    commit: abe236ee00cf90cfca6e36e65c00435d5b21f50a
    licence: NVIDIA Source Code License (non-commercial, repository LICENSE.txt)
  facebookresearch/vggsfm:
    url: https://github.com/facebookresearch/vggsfm
    commit: e1d9d2eb2b3575525792206fb94b2c749c58dc50
    licence: CC BY-NC 4.0 (repository LICENSE.txt)
  facebookresearch/PoseDiffusion:
    url: https://github.com/facebookresearch/PoseDiffusion
    commit: b138198e2891a0f1a1c3435614b9490adb7fd4d6
    licence: CC BY-NC 4.0 (repository LICENSE.txt); the sample is from CO3D (CC BY-NC 4.0)
  magicleap/SuperGluePretrainedNetwork:
    url: https://github.com/magicleap/SuperGluePretrainedNetwork
    commit: ddcf11f42e7e0732a0c4607648f9448ea8d73590
    licence: academic non-commercial research licence (repository LICENSE); frames of the TUM RGB-D 'freiburg' benchmark (CC BY 4.0)
  naver/mast3r:
    url: https://github.com/naver/mast3r
    commit: f5209afc300cec36239a7ac992263f36847bbba0
    licence: CC BY-NC-SA 4.0 (repository LICENSE)
  KarmenKei/HiimelOyunUhaan:
    url: https://github.com/KarmenKei/HiimelOyunUhaan
    commit: 51865e8bb73d958ba349cff455bf397a99370d76
    licence: 'CC BY 4.0, ''Photogrammetry Test Set: Skull - Cameramoves - Flash - No Background'' by alansartlog (skull01/README.md)'
scenes:
  buddha:
    source: alicevision/dataset_buddha
    folder: buddha/
    what: a statue, all around, outdoors
    selection: train_photos
    images:
    - {file: 00006._c.jpg, path: buddha/00006._c.png, source_sha256: 905d8132f5877d3e0d9f8b764633a1971ee89dc61f0de81a2c6ba7ef369c3798, sha256: d1762a80832afd20c50b3bb6770ceb10c064e2b0dc501f2214478037e167a0a5}
    - {file: 00007._c.jpg, path: buddha/00007._c.png, source_sha256: 5dcd5ccc571520ab8cedc156be859f44279cfb16786af6083d0df6b190fc912c, sha256: 79f8e933f189254da26458ebdc069d7e271703198043a6809aaf13ddc8cd1a8f}
    - {file: 00010._c.jpg, path: buddha/00010._c.png, source_sha256: 2affef598f9965e4cfcb17e531d7bd29bb344566518920aad23d38275c247d33, sha256: adf894585485fe6c608d0d6867f0ba7ee76cbe9fbb712852250c416cbb47343f}
    - {file: 00018._c.jpg, path: buddha/00018._c.png, source_sha256: c85ab8f07d65d6f91fd53eef05de196ac056529ce5f3ce448e725c96dde64ad0, sha256: ba543ec2db59f4984d23f20bbd12eaca798e460f9ed425400a0fa383fb9ac3df}
    - {file: 00028._c.jpg, path: buddha/00028._c.png, source_sha256: 1e17ed1d931b3fa3e29e05315a9de9beff071048d4413caf7e25bbe98e071215, sha256: 8016a673a2530177dd782d9a270bf69d2a86effbb0e098238a3caa038a921623}
    - {file: 00042._c.jpg, path: buddha/00042._c.png, source_sha256: 3c24c7333bfbd9fb7667dee97bab4b0caf55df0c718338b72564fc682d52a360, sha256: 78bf57d222aec5137bee1459d66fdead1773c94743aa96fd35fe709691e4b6b9}
    - {file: 00046._c.jpg, path: buddha/00046._c.png, source_sha256: b294d9f2de749b9ab7862582da05d6ad1ddfb424eaf089d1e048ac65fc8fab3f, sha256: 11595690f4785b7c34dd2e9f71e22b8d5c2b74be027aeaff63ef26b100280035}
    - {file: 00047._c.jpg, path: buddha/00047._c.png, source_sha256: 7e57f92760c0dfc83f2b3f8953c412ce5df8fc551d55a90cb9c8442095891693, sha256: 6444dcf4f98006339319dec818d88bfbce387c6797a5d152cdd470f7abedaef5}
    - {file: 00049._c.jpg, path: buddha/00049._c.png, source_sha256: 7a33e9afe15e18ae07e921658cdd6587028d3991be439bf66754faeb7f43a08d, sha256: 79b6ae1dbd3a247e8d2f3e7f404866d01a6315708571832efa41c90ec2a22b16}
    - {file: 00052._c.jpg, path: buddha/00052._c.png, source_sha256: 1d8b68b9f3b1a17ac6736d239ee5e369e745cc7543940a8b364e5fd046433c37, sha256: e728924a847f038d2785e3f25bdb895bec4d2f7b64779c733e23f21f48c93ee9}
    - {file: 00055._c.jpg, path: buddha/00055._c.png, source_sha256: d5266845dbbe58326bfcd161efa343fd7675b7bd828a0cae37fd4545c1ded24e, sha256: 53b20d0f1839e569def06b4cb2dbc3185ffe19822a55f8626489c9eb7a65f936}
    - {file: 00060._c.jpg, path: buddha/00060._c.png, source_sha256: d48fbc95c3ee9647ee848a2a0c1d88d69b4cb059b1e3eec5e22fc691413c8792, sha256: 063a180399733b1dbc329b659da6525015119dd94b56243ee1bc45adc0e2f4aa}
    - {file: 00065._c.jpg, path: buddha/00065._c.png, source_sha256: 193b8c5074ea1320b634bbb50aa9b1cdb12763967b76f16d9e0233456e9ddb66, sha256: 561f9cbcf8305021842c5d48e794061a0622ac4a132f2c4ad7380cdc35c0abe4}
  monstree:
    source: alicevision/dataset_monstree
    folder: full/
    what: a tree sculpture, phone photos
    selection: train_photos
    images:
    - {file: IMG_1025.jpg, path: full/IMG_1025.JPG, source_sha256: 03da95f149c8822132976d9cad7fc55c8bd592ab6045eab906c301f11cb33d76, sha256: d8c319540f8880598bcc371b48c1efdead9aaf8ad7b3c3854692d6e28049cde7}
    - {file: IMG_1027.jpg, path: full/IMG_1027.JPG, source_sha256: c4b53f3d386f4dd4993f37bd69adba5e52be22b50b66555ea0ac059ce0fb9660, sha256: 4546efc01ce58f0975d27ca53b984c31423a44695f9c5bfa15ceffed1c465b8e}
    - {file: IMG_1028.jpg, path: full/IMG_1028.JPG, source_sha256: e75598533533028c67ae208fda517b022c962666492bcbaaf4fa983c7d1e28e3, sha256: 6ec4a4cc522b00bf82fc0fdcf0aa2efc470a7d7c2e69d881e78b2412f25b9608}
    - {file: IMG_1029.jpg, path: full/IMG_1029.JPG, source_sha256: 7860003da93924f778b7ace40b62798699b0f358346aab135bf3a0ae6995f29d, sha256: bddb9cbad29723f021cfb573f44f7cc66aadd61a58a3d727d3260e360533870f}
    - {file: IMG_1036.jpg, path: full/IMG_1036.JPG, source_sha256: 0c334dd6c89bffb1df760ed449f4f81cf514a17ba798ee6d2b7b6a4d1dd79458, sha256: d9ec72ea55d5d9d3034a64fc0a88c61d8eae8e6fe21d71e248be99d87aff1441}
    - {file: IMG_1037.jpg, path: full/IMG_1037.JPG, source_sha256: cbfa9162f33e8026670bc802191d40f24b7b6f74e3e205770d14951503814fbe, sha256: a0a4ec399e20255853bf668d6c90ed602a3865386af3993632012565f278b3e7}
    - {file: IMG_1038.jpg, path: full/IMG_1038.JPG, source_sha256: 4246301da1a5f8eeab78e8e3a391108d6ef2d61de54d9d53e22d986b684b8922, sha256: 6c1baca5c372692402b1cd837f8f63154449330df8e515991e3ee7a377a81494}
    - {file: IMG_1040.jpg, path: full/IMG_1040.JPG, source_sha256: 9ea83fe99843d48fec17cce7a9a33d874e821536cafd092881105cdc82017bf0, sha256: ccfcbb2851ff8ec07060245bd66f94d3cfef8fd047ed641c2c31c4270595ade2}
    - {file: IMG_1041.jpg, path: full/IMG_1041.JPG, source_sha256: 7a554598e0014b32813987278e41f7084edd407d9345e96518031bfca5758cd3, sha256: 6aa124d94bb724b137c66dc6cea2cc427a3901344933bc0dd93c2eaf56e08876}
    - {file: IMG_1042.jpg, path: full/IMG_1042.JPG, source_sha256: 8da328e5069052b33362d660483a5a237fc9c64d686adbecadfd2033d536e4a9, sha256: 2bb93d54daba448b049f4500e3c1f0c6a0e2f41e5fe4b8612c564eb2f91e684a}
    - {file: IMG_1044.jpg, path: full/IMG_1044.JPG, source_sha256: 3d8eb45b574ed823040450ad06580312d97fd1b68fcc0e62aa3588ca12817642, sha256: 03f5e2b2d9a465356ccc731e4aa7fbc27e1799d2ef755096035e10669b42927d}
    - {file: IMG_1046.jpg, path: full/IMG_1046.JPG, source_sha256: 003cd722158ae1776c05fbfc6f7a7013cc52fc7b77ab9dbf14565026a18b6d9d, sha256: 461796fc6e55a3f98e5fecff51aed68bf1f897f95888f301ae3e5ef6b0da3edf}
    - {file: IMG_1047.jpg, path: full/IMG_1047.JPG, source_sha256: 44e2c3a72aeb3b3343277f8651fa1fb8b95e6bbe1994520461fac77f709c2544, sha256: fc71e3a7b9ca79691ab2bc6714ccb560748e0b48be139177c966079ff20d5d40}
    - {file: IMG_1048.jpg, path: full/IMG_1048.JPG, source_sha256: 1864872b5804f3d7fe4be9e049af8fa4dfaf41bc58dad51c404717b15b6172b3, sha256: a03b7eb52fd6b061cab139094d3a4b761e8bc746c9cfc0058789e0bbfd3ae22f}
    - {file: IMG_1049.jpg, path: full/IMG_1049.JPG, source_sha256: cda3914c719f9153e7bd459acd03718c98b80d612bfb82c6137c9e2f6f10f909, sha256: 0024bf9d0fc1f5044b2b4f5a565a53a4e517d5ac3c4b1852adcad1999006b739}
    - {file: IMG_1050.jpg, path: full/IMG_1050.JPG, source_sha256: 52683490c500b85d3e8090e73eb6084227b1df19197e81b7768d5c5dd6dc3507, sha256: fd39f7968fcb910c034e04b75f0ed48f90b7f1925d5177beaff653cad1ef583f}
    - {file: IMG_1051.jpg, path: full/IMG_1051.JPG, source_sha256: ecd4637514556294ff7686bb42fa31a1a0f3fab4ee059e63d8687c836c93d2c8, sha256: 093a02267812f6309f4c82383293f82b2f211319273718a8b087d49b1ab0da79}
    - {file: IMG_1053.jpg, path: full/IMG_1053.JPG, source_sha256: 43c403353f8bb837c545f3da1aa512d3d4a243025738a399d791b7fc5c32c0bc, sha256: 6fef6044bb8ec1810fe9cdb82781bd0fec65cefe2c097b042d4dd4f410e64db9}
    - {file: IMG_1055.jpg, path: full/IMG_1055.JPG, source_sha256: fbe10af5f9228928319f4307334af3d9f87828e26d1b4b68d3925d8047cec705, sha256: 2b5939b6eac98fd0740e76318a1e697fd501f87ba6f42220c0b74f828d16dc53}
    - {file: IMG_1056.jpg, path: full/IMG_1056.JPG, source_sha256: 2e55ad082b1338799ff0316562e0881072f015ccec6c2f4b498e414e63a89bf8, sha256: 82abe9fd64fbc0910dd23bd64cfa68fe1a501897f08dd9080de3e41fe8a8d31b}
    - {file: IMG_1057.jpg, path: full/IMG_1057.JPG, source_sha256: a829a697f698fe105eac039aa35a783bf0b846d684a8f89fa408b9d9ce1ce8df, sha256: ce4ccdc64bf0de383c429aa3f91e7699bf1d6c80fd3b6dae682e89da13ac8f1f}
    - {file: IMG_1062.jpg, path: full/IMG_1062.JPG, source_sha256: 3aafbd32d6fa70c5cd16f591a30e31ad4f29e81dd65f6e9835c306e46ff0485c, sha256: f0b5e275e5d9f10db5894ad246c7d69f251b497bf629316b8c0f335ca716e4ab}
    - {file: IMG_1063.jpg, path: full/IMG_1063.JPG, source_sha256: f1690c90eba71cd961e880b31cfea178767f75153b31c3376551af43e5f6a070, sha256: 521979c0abc160515cc5b82f552cb024e1f42f4d485237ec1eebf6667f55f7ee}
  lund:
    source: mapillary/OpenSfM
    folder: data/lund/images/
    what: a street and a cathedral, phone photos
    selection: train_photos
    images:
    - {file: 01.jpg, path: data/lund/images/01.jpg, source_sha256: aa9431fde8e3ebeaa7467759752bb07354c180f7a790245374e621040367ec80, sha256: 759febde9dc346b83996b0a984358b4623765a18158ab594d15757c6e31b9827}
    - {file: 02.jpg, path: data/lund/images/02.jpg, source_sha256: 8c71ad54a09cab1a3e82a600e1288494220e76f7f91034832e06eeef0ba694a8, sha256: c901d49310917ebf311d0597d37c55337439039eb3b0db1c12c0e1e7ce445648}
    - {file: 03.jpg, path: data/lund/images/03.jpg, source_sha256: 7fc0535a10e192030ee862512d86e88c62e57b28d176207a288c5015b3d59457, sha256: 04f6d26f4a0220d6e80b803e03565b899709ae38d6271f089e27fcf2e857589a}
    - {file: 04.jpg, path: data/lund/images/04.jpg, source_sha256: 8ee28fb1fc74a1fd56e464fc04618867b046cda9308be8b0c419f07defe2393f, sha256: dbd661ea68c7e8c395f1791789c27a046da16471d24780bf7545c3fe3db82693}
    - {file: 05.jpg, path: data/lund/images/05.jpg, source_sha256: 8b1eb02d9e1b2cdafb9fcf652c608c5ab871d107237643253063bad9a7950516, sha256: cff4c7663817c1a07550469e459c6ed47f2699549b4b5224b6531af64abc1b3e}
    - {file: 06.jpg, path: data/lund/images/06.jpg, source_sha256: 483da3ae173a9096a353628a39cea087056505df3ba2b152639198205c132b47, sha256: 609657baae530dba7df71e21f32b955cf9e24a47489b1ddd59d6d30494f9cc1d}
    - {file: 07.jpg, path: data/lund/images/07.jpg, source_sha256: f7171b8f82c9eed62fcd52dcc8a6b327f1224a6e7ab8a4ec08e39b2079b11054, sha256: 026c28af1142b11d8248a8d8a6ef26c113049cb3e6855b77bfea6e359c22760b}
    - {file: 08.jpg, path: data/lund/images/08.jpg, source_sha256: 5ef8e20769eae3a3ab56d840b1333c4c064bc4fd90dde59c4bd4ca5c202c3c7d, sha256: 0dd9d408ec491d6af66467fc3bd2693eb8a14ffdff88783e21c23b154f3df204}
    - {file: 09.jpg, path: data/lund/images/09.jpg, source_sha256: cc55812b5078f504783871b30c891fa0a459a45de7b9de00f6562f7af60314d4, sha256: df7b9989428c6691715bbef0657882eabb36064a4386a244af53998c75b0fb06}
    - {file: 10.jpg, path: data/lund/images/10.jpg, source_sha256: 63b89014c0cb51dcaa89490891e61e7e207b6fd989b7d0f9c95d6e8bf962bbe3, sha256: 71c313ec512217b7583ad20d598136685787e1b1227ae2e7b9febbceb381eafe}
    - {file: 11.jpg, path: data/lund/images/11.jpg, source_sha256: f86a1ded714b84e77ed8e3c23e54ff97c7837d8682669642b377e9f78a8eb9b5, sha256: 5580a57fe8136523d4ef794210b33f8c04798b4b3b8f871d088366c825532bb3}
    - {file: 12.jpg, path: data/lund/images/12.jpg, source_sha256: bf250b3ca3fbd48768620930e41be3445dec95ca99a6687c9e6e40615d6dca87, sha256: ba2dbb2a8ad901ff02c162c052478142b820e3a34405c0235edc22f7aa96367c}
    - {file: 13.jpg, path: data/lund/images/13.jpg, source_sha256: a68c05479f80731aaf6152c95cccd02187649f5baa94f72fd7e911334a2b0fe5, sha256: f3f5a67c9c7d55cf99b406815c5e2b4718b77692e21e81784f017e259dd58fc7}
    - {file: 14.jpg, path: data/lund/images/14.jpg, source_sha256: cee7a9404394a0b6a7b0d515654c27b428c2ec2e10cb26ea8382a0301b9b9ce5, sha256: 1f5767af36321bd6eb7f904daf1c32dc61609934c6d339bb2d9f53ca9cc60e4b}
    - {file: 15.jpg, path: data/lund/images/15.jpg, source_sha256: cb5cebca5849e364ca80fc4fbbde61afcbd554d9d1a4dde0ebe7701327c36b4f, sha256: 9b2b3ee1982bf804ef2bee446cf24cada91c5b502622d5cb4b7e8ce6b5a008f3}
    - {file: 16.jpg, path: data/lund/images/16.jpg, source_sha256: 5efba58196180b0b567c6ebe281062263f73439706317feaaa0c1226f124fac3, sha256: 44e0b754819e34d39fbe45c1adaf8481bc105dee1b523cfcf48d5177a484b27e}
    - {file: 17.jpg, path: data/lund/images/17.jpg, source_sha256: 3a72b8742f4352ce1c1ae6c12cb7fc716e9437621129ec51f8555aafbdb323a3, sha256: 456aa8cdd99ec8a8c71595537254f0d35697e19669baf92d4ce41152789af0d0}
    - {file: 18.jpg, path: data/lund/images/18.jpg, source_sha256: e1250c26d6fc5cc556a047f18d74c6a439b8d3eaabcbec97d7cb788b3b8da180, sha256: 04fb125d71d74e4a368bd5a1773cfd59e32a23fe045cb1bc352495b57907422e}
    - {file: 19.jpg, path: data/lund/images/19.jpg, source_sha256: 7fdfeff7e402dfeeade466099e1dfab7d47659a6f4178ff2ca62250cc8c59910, sha256: a5c19e2cfed4d6227b917d53f65f5daf1c7a898028fbd7cca752a0ae1d18c950}
    - {file: 20.jpg, path: data/lund/images/20.jpg, source_sha256: 37914035552b81f8ef670dac15bf4fb2c4be22dead2552d71d114832cb1ea26b, sha256: a9e65a805f32776e4ee3b460b43888b6dc8a268af0416ccd1dec09fb6bc8b953}
    - {file: 21.jpg, path: data/lund/images/21.jpg, source_sha256: 811cc9464cbbbf2ff4225cf063a716d0451066b78e30297efb818e741fbf4504, sha256: 76b49550288ca0db30fbf8561696fb2755f62bd440b4165323e23a67a704ae94}
    - {file: 22.jpg, path: data/lund/images/22.jpg, source_sha256: a2d096dc10af9f2fc0775851e96f31ca2e0f3e5b9e6a8636c475fccbbdd63bc2, sha256: 6b289043b9b2b009d1dab01475894d41e83168c47401cae675aa4f3636614b6d}
    - {file: 23.jpg, path: data/lund/images/23.jpg, source_sha256: 6ae2b584359231d1770943d9ecde9902ea754c98dc134ff47427ab5b738caaf0, sha256: ec80827940eff55a2d5a47bd06090df5f01da90148b2f6add4677441b1149c5b}
    - {file: 24.jpg, path: data/lund/images/24.jpg, source_sha256: 7b620f401563091f7fa0f9ac1a83708f4f1060fe31423d6a96680e2f0e28775f, sha256: 35ce4addf9b58e53ba325643cbd49bba555d25214fe607fc7df1085594ac1279}
    - {file: 25.jpg, path: data/lund/images/25.jpg, source_sha256: df34354e9090906187bdbaab90a0e7e924bd9671b7561e086f0cf4eee6ae04cf, sha256: 1a5f5516323fb921559407653b35070e0770a58103b4d7f50d92185a7d9371a2}
    - {file: 26.jpg, path: data/lund/images/26.jpg, source_sha256: d8b7b2855a822a8f2beaaa8df90163a3a16d14949a9ddfdce4d218cb13034d0f, sha256: d9f6c081a7fe61bd35f8388bca606d38ef65527e9ef85117f974b21333baf3b6}
    - {file: 27.jpg, path: data/lund/images/27.jpg, source_sha256: bc0a6b68e350e1f35dfe107bf1b40e1c750fd7e60083db69525a77d8fcb9e3e5, sha256: 26d19a99a29b7d92b1b51eb0747d142c4d6f841ed1375c1aac3183887a833e62}
    - {file: 28.jpg, path: data/lund/images/28.jpg, source_sha256: 9a3017afa5867e40c643f505e8d59d3a14fe5b999c0ba39a6db6314707cd7402, sha256: 329fd350e4cf54c9b5dd371254d1cee2ef74dd51d899f79a73cab3f3a29d8138}
    - {file: 29.jpg, path: data/lund/images/29.jpg, source_sha256: e7d597bb1abdba7eb03d0228f5c5c5037c46e612559278f314270058e9bd543d, sha256: 49304b4cadd740fb1dcebd99dfd01c9ef876d0740b2908126b51b67bf610c070}
  sceaux_castle:
    source: openMVG/ImageDataset_SceauxCastle
    folder: images/
    what: a castle facade
    selection: train_photos
    images:
    - {file: 100_7100.jpg, path: images/100_7100.JPG, source_sha256: b475a1f74cd54536b6fe186fb165431ef0ee502f56b0d9895d6da576e364ee1e, sha256: fbede732954341e8d983dc95dfbceba8e76c5bc99b2276e6277f98bb94d707e4}
    - {file: 100_7101.jpg, path: images/100_7101.JPG, source_sha256: 05de696ef02054a3d22af94f48fa3cb88df801cfe48561ad82010a130f408723, sha256: 6b3653b4180d9f4c5ab6d00007c19702a14fb6c85c1c6b3f769ccb7657041452}
    - {file: 100_7102.jpg, path: images/100_7102.JPG, source_sha256: 9c25103cf8411909773a189d524eb959a0f8a9ac74a1632b3ca343b605b7e034, sha256: 6123432960a8e713e3c42540f03bfcb9dfae9ef5e2b576fc3a237203dcec6390}
    - {file: 100_7103.jpg, path: images/100_7103.JPG, source_sha256: eebf00b09b773aff229e53c4d8c744c5f64f3c004fa8edece0f3d8c917a19411, sha256: 942dbdbb81c4b2f830b2f410571c6db84da12a30d32f5bceda9ea84bbaf688f3}
    - {file: 100_7104.jpg, path: images/100_7104.JPG, source_sha256: 3b18d6112bb68aa15e1e20d3be234ea4fa88ecf349f42d89bd7830d75ebe4fc6, sha256: cd8d4e3611dcdad14434126465e0c559197238c065c3a80a188a083c7a3c29ba}
    - {file: 100_7105.jpg, path: images/100_7105.JPG, source_sha256: e67d29ccf210fab3227fec99e5a32862d3266f81bf4694eeb30cbe984a0b309f, sha256: 9e2f76ec97b3b4644ebf620167984e8a7edd60e5ab2fb1077dbf50624396945c}
    - {file: 100_7106.jpg, path: images/100_7106.JPG, source_sha256: 83a977d2a1b5eb733c88bde10646e649ff87f75a94faa240354907920c070cda, sha256: 781c802a31a55a9318e7e153d50e1417fa0fdfb27310ac4ffe9be35bf7ea15f8}
    - {file: 100_7107.jpg, path: images/100_7107.JPG, source_sha256: 7719235b80e88646ae8dfd8fddfcfcb4a03d4ef9133a62a551004cd5ccfd86c5, sha256: 6c1de1efc1354880b2da69ead36d6032b494914f3f86f1ea47af7811dec78b95}
    - {file: 100_7108.jpg, path: images/100_7108.JPG, source_sha256: f1e6fd28a291337d578488a70c713f580d53f4d5073a66659a0d2401ff7071b2, sha256: 21f045e0adf14769066cd8e27fcd6735c49f78600bbe99054bd8d8f21717c3b8}
    - {file: 100_7109.jpg, path: images/100_7109.JPG, source_sha256: 64ae29fe51d7f45f81edec73d9004d6c99e1c198192487aa9e3d00ff4cd3d433, sha256: 23e699aab7c291cc95287e5f4a9e8ec980bc908d46ff58d9ba30da7394173a08}
    - {file: 100_7110.jpg, path: images/100_7110.JPG, source_sha256: cdc7bd37efaf04e6c84f7cc3cafdf5e6890b01756c936d60faae53dab95bf8e9, sha256: 619cf7d682bec3e15dd7ccbe76efd23951dd416f0b36837a70273e00057db78e}
  kermit:
    source: snavely/bundler_sfm
    folder: examples/kermit/
    what: a toy on a table, indoors
    selection: train_photos
    images:
    - {file: kermit000.jpg, path: examples/kermit/kermit000.jpg, source_sha256: 19e0471ad8f661a17a0905a30d706eaec4ab42ca0553ae59b0f579f278d0aa8d, sha256: 6fa3aaf4ba0bbd596224e4c72ad84be34278d8f0498869a1a92a9f843574bc0b}
    - {file: kermit001.jpg, path: examples/kermit/kermit001.jpg, source_sha256: f28d7572800a762f103d8b5458c58963299b107019c7fd0cc06993613ac27036, sha256: 2ef48e082170858f5ddb1cf5e1c1ee391612d27b64edbd2d246dc367c15f83b8}
    - {file: kermit002.jpg, path: examples/kermit/kermit002.jpg, source_sha256: c9467ce73a9498fb806b015b0784a2efdde6291cea7ae0f82cc2d58204029e25, sha256: bc778d4db70a303d346f46bc009c543981694a4b394e879c16e71e2a76b07436}
    - {file: kermit003.jpg, path: examples/kermit/kermit003.jpg, source_sha256: 6d44ac5844d47b6b5799f99b61771171e24891afd31c30af7534ad3708f5b757, sha256: 2f55cfed45ca2c8b8dfb8b04a396eea6c0d213af5584bc3dc4f219ec5a014471}
    - {file: kermit004.jpg, path: examples/kermit/kermit004.jpg, source_sha256: 9d8d8418f298fe4f1aa0c3a0dfb1ec14081daf3712b82c5ad9bde4d03aa05800, sha256: b9a6d590f4c2e50d62ad9f9809b97bea7d961377c361f019bfad8a6377685d78}
    - {file: kermit005.jpg, path: examples/kermit/kermit005.jpg, source_sha256: 2eefe44d07bd309e6ced531678fc7fdf2386d21229a37a824021a18e007f2f01, sha256: 48edf5916168e4043a045135d77ded5db8116a18f9b53d39328d89e94241bebd}
    - {file: kermit006.jpg, path: examples/kermit/kermit006.jpg, source_sha256: 295ea11dc24b23922807d5306f78fbd899305344b01b304225ed251e45554787, sha256: 561ee1c41397c438009bc20e31c3d649bbed6dade5ed224811c4e475a3db9469}
    - {file: kermit007.jpg, path: examples/kermit/kermit007.jpg, source_sha256: 7f3c704282380ca629fa570bfcd8572f7710ee999cad9d3763c9c1c2dc1d21d7, sha256: a032bb662dce21c163fd5b530f5c2e013fe81da41af5781f7bcb485c14d214c8}
    - {file: kermit008.jpg, path: examples/kermit/kermit008.jpg, source_sha256: 7af507ef9d273375ee3e3984915c8151feac61337dfe25f86d1f43b5697e321a, sha256: 39271ec879f08df4c25e4b1d9c49f87bd0b232e3d583f59117df26772cae8c6d}
    - {file: kermit009.jpg, path: examples/kermit/kermit009.jpg, source_sha256: b924e1be9926211a6b2b1a221eff301ad5580fae450986c9c1f28e0381b210b3, sha256: d7b469c12219811a06a9c0aee6d520b06a21dd4cfce1e8103230fde8a1879a2e}
    - {file: kermit010.jpg, path: examples/kermit/kermit010.jpg, source_sha256: 5a323c15fdb8552cebf989c381531f1351fe940b4c3b33159080f0a81485db93, sha256: ac00de43659c591f3385170ce48de2441e92062d66dce5639c4140e8bf303ca7}
  et:
    source: snavely/bundler_sfm
    folder: examples/ET/
    what: a toy, indoors
    selection: train_photos
    images:
    - {file: et000.jpg, path: examples/ET/et000.jpg, source_sha256: 1588bd17ffaeb8ae434ee2e7da0e7f7e44fec35f405fb8da8c39c92c08469968, sha256: e6c0ee083862ca7ef6317c81c4ad2f5baacab0f82a593b4cc3469cc67cd560b3}
    - {file: et001.jpg, path: examples/ET/et001.jpg, source_sha256: 8878a030b258e44a9ac98bad8f7d3610e91b8d0a0962226b3f14c15e5d29f07e, sha256: e47a21b3a7f20ac128305bd83458ed76bb718287f4fb9b91c3a2c18550087825}
    - {file: et002.jpg, path: examples/ET/et002.jpg, source_sha256: b362d4875ee7723bd97b7d0e1b7870666c74a941c5d92c0dc6d5d653890a3da6, sha256: 195bdd38e5e4996110c56d5c95e4e08fbdb26b195c57da54439cb2a33370de68}
    - {file: et003.jpg, path: examples/ET/et003.jpg, source_sha256: e448a98486d3f03027ebf26b8561a6108d3755bea7f9d41ffd6dca40cce6941f, sha256: 23e8f8390a0edc60237613af79470895af847a2d02fc39f0efdca5fe82c44bf1}
    - {file: et004.jpg, path: examples/ET/et004.jpg, source_sha256: fbb54ae739ed5e4fc9dd3dfa344bd69a74a597bfaef3375c0c9dbed4a6125d6b, sha256: e7436eb3182a0c964e2a54be7330a0a078aa109fac21d7b5310156eb1335f715}
    - {file: et005.jpg, path: examples/ET/et005.jpg, source_sha256: 35e5b8feb72b5fd958ebb8db10360c8d259241e2761181a386f48b24b609e799, sha256: a9144bf53cba474f32c478bcb5b169cffc0ecf9a1f2402a127d842734ac4b9c7}
    - {file: et006.jpg, path: examples/ET/et006.jpg, source_sha256: c0a98bc0e8c69b11768a547abcfcc932736473b03be88c1b86e7ea252efa7a9a, sha256: 31861c03e07d3f91fb84354f1de1c3c5f8f9361191e8bf68220d7be782463926}
    - {file: et007.jpg, path: examples/ET/et007.jpg, source_sha256: 414ed778bebb2c6af87523b1aaf42160c5ff2780e5ffc05f1fe40730f16c7370, sha256: 2359cb7cc2dc7b8ce1f289c5b276c342bf5567be9a52ee07ac6e73fde7e9367d}
    - {file: et008.jpg, path: examples/ET/et008.jpg, source_sha256: 621df493046614003e5c3e9ebb2b3d37f6bebd23c8c20a1e89ed4373ff181182, sha256: 31a749c29b6a106eed8ac43ab41ff1ca3055e8be0baa3504b4426a63d3584d4f}
  fox:
    source: NVlabs/instant-ngp
    folder: data/nerf/fox/images/
    what: a fox figure on a table, indoors, handheld video frames
    selection: every2
    images:
    - {file: 0001.jpg, path: data/nerf/fox/images/0001.jpg, source_sha256: aef0a5c306c640f0955c0f27642dee876723ecab676b424b7c67c368ec21b16f, sha256: 9491db1c5523c5c34ace70a20fdfe687518be0f128b87144a93fa5da7edb1623}
    - {file: 0003.jpg, path: data/nerf/fox/images/0003.jpg, source_sha256: 053c7fb24ca18b2e76329c8f98ee671ea99068a9004acdc09c4e6b75d4084e13, sha256: 9b0a8af1c7e14b1bce1783b6162072a22b83b3891e73623f13b72109bedf067a}
    - {file: 0006.jpg, path: data/nerf/fox/images/0006.jpg, source_sha256: 2f8886b3c7cac5602902f7bd59ad7c112da7beb146c04aa1fdabbb7b220eef04, sha256: 957ccd33ffce8e80216189250ec902c189854d760dfeb32c8e13d531c3a4a4e9}
    - {file: 0008.jpg, path: data/nerf/fox/images/0008.jpg, source_sha256: 0a4baa3e03c6d5c3d73db152020c62b7e1445c63130722a92d3dcc42eaab5528, sha256: ca8702ed85c116f64dd230a4fbdb1622f54d824d774e1c4212765c068f03d973}
    - {file: 0012.jpg, path: data/nerf/fox/images/0012.jpg, source_sha256: 0c42740859fb5c4ecf4a680eb5d18fdd0ee93c7d788efd39c22be5eb53ab8c50, sha256: bf5a4e01967969c4d9423c0ac1548b518e13007da02ad446549aa9d46f898924}
    - {file: 0018.jpg, path: data/nerf/fox/images/0018.jpg, source_sha256: d2ce02c35d25c49a4034b31c248e159a8f75adbde144d6822b4bddf7860a547c, sha256: 37826bb9fc711727b66857c525c2fe4fdbcb2779af809d2f140211c3aea99fcb}
    - {file: 0021.jpg, path: data/nerf/fox/images/0021.jpg, source_sha256: d2cfbfe371583c0b1237dae330a79f57870452fd0e7585f721935cd33a550938, sha256: 6c22f9c7ccc41c3d76bc2f56db9abaf5782a6f2ef6bf35f112168550d1162909}
    - {file: 0025.jpg, path: data/nerf/fox/images/0025.jpg, source_sha256: f7b3edf15014dee1deb6e8edc52423a4beb5abd73c425e8ea94ee8b3c28f397e, sha256: a597445ccf8380ded9c87c4afcfc557852ee65f77cb7ecc8f32254218d5e0155}
    - {file: 0027.jpg, path: data/nerf/fox/images/0027.jpg, source_sha256: 6e3e2683b4c0ee86067b17b9aef2a818149205b33927da133ad7bed3f61979f4, sha256: 903dee5680bdd126e86bbdeffb61bb067004aaf752bc2380dec0f3895a3db9b8}
    - {file: 0030.jpg, path: data/nerf/fox/images/0030.jpg, source_sha256: 3126fa028931cf38cab78b692bde131e22b4189d8f6f010bb86bb8723de6324d, sha256: 6e89986d1046dd54a9359060b3dc0f809df2856f45cdcd01aef7c9aabcec470e}
    - {file: 0033.jpg, path: data/nerf/fox/images/0033.jpg, source_sha256: e631b9c8df1d1c3bdcc8afbec2afb40564fb398db3f4c145bef4b4f72571fc83, sha256: 49624f0294f73667f48bec52df968ffa526f56fbd6666a05971b6d1a0ce92d1c}
    - {file: 0035.jpg, path: data/nerf/fox/images/0035.jpg, source_sha256: 8117f5c5cc4a79b9e332f60e18805b023d9bb8a526a151fc4ec88b7e012e7579, sha256: 3f3ce63114eb57ef9dfa67210dfbd2c02fe8240882a764c83c284bb8a2b48910}
    - {file: 0042.jpg, path: data/nerf/fox/images/0042.jpg, source_sha256: bc02122cef2624089c65304d49b80a02e3056285d67f34ea2c40dde6003ea880, sha256: 211a8c462b649637b2b330eb27ab658f1d7d6e539bbb5d2dd6f323003aa86a5e}
    - {file: 0045.jpg, path: data/nerf/fox/images/0045.jpg, source_sha256: 62a0c5eb024bd76af09b6a787f34333ab44ddeede8d4998dbff5d1241a2101b0, sha256: 5b8f3b85d37f109751055a82d49f53c5fa70480b8044588d2e49915fc3ba1219}
    - {file: 0049.jpg, path: data/nerf/fox/images/0049.jpg, source_sha256: 175d38ce8fab0d94cadc1b630c0e0173d61bb427b3070e8830fb3c7def112ba3, sha256: e3141adf0d904fdacbb2ebf91353b60115f4b37563d0a24091a17be8ca7da537}
    - {file: 0054.jpg, path: data/nerf/fox/images/0054.jpg, source_sha256: c4d5af7198188dbaff6d1aac6d1769fc1ccb9a2a49222d30e1ce65b2f2ef4c17, sha256: 2fc31a5bedac8903f972c3df6f76ca60312a00614b64d8a36cf02904649c1d96}
    - {file: 0073.jpg, path: data/nerf/fox/images/0073.jpg, source_sha256: 3e6e1ce2abd35ce0181ac98924c3849dc7c141ff2129ac50a56b10c3f035a548, sha256: a5f716f60b005a2dd91ce8b9b9caad691b70745fd98d7865252b55866e861cfe}
    - {file: 0076.jpg, path: data/nerf/fox/images/0076.jpg, source_sha256: 7a730a5fb453ce41dbb7567fb742dc6d0d476ac1c996b59d84fff1727d5c3e02, sha256: cba0614a6e1db4d5862b57a69fe22033d2852acdbcd1389c40e02e7499bc7fb4}
    - {file: 0078.jpg, path: data/nerf/fox/images/0078.jpg, source_sha256: d8416396fde3fc5f1b56140b34a88d69638029b95bffef35c3facb3dbe279e89, sha256: 02eaed7cca382976d3fb62946ff89c9918c3b90670f9901fbb86e3f9b5c770e3}
    - {file: 0084.jpg, path: data/nerf/fox/images/0084.jpg, source_sha256: 72adaaa6cfa520233863a712f14707682993a6de05294cc09ddeed3b572940ac, sha256: ce2a12c42a84916f736aa1f48e40af080508ea4296b87a880d986c550d819412}
    - {file: 0089.jpg, path: data/nerf/fox/images/0089.jpg, source_sha256: 302bf82cc3967480e03965153e9c2238ef2467cc63e940182b497b8e89e37e8e, sha256: 4d0288e0cb3403adf96f682c1c0e434cfca8818776259e21a0e67e8b499f72b7}
    - {file: 0094.jpg, path: data/nerf/fox/images/0094.jpg, source_sha256: bc598dbd8e3c37ec779224f594c1db90759c724215c866b6db7a3aa6386e09a5, sha256: 03149da47152fbb52eca6f68e4227cab4d56b14693433fb189cbad4b054e1aa6}
    - {file: 0103.jpg, path: data/nerf/fox/images/0103.jpg, source_sha256: fc3ed4d18f48fdf9b05d62876e1f175e880a4c0ad3eb773dbe45306d60095468, sha256: 1aaa5a84672bd9f9f93ce2ef72bfbe26bd23ddc2da031ffd6e0572d859e35476}
    - {file: 0107.jpg, path: data/nerf/fox/images/0107.jpg, source_sha256: 97193717a93db549d8a17ec309f3aa59d233a1edaa2784bc7b98eaaefde7a6e3, sha256: 0c6164684b1d50cc7ff209efd80efbd1807dda06c49d15cd28bdb30d1da0b5df}
    - {file: 0110.jpg, path: data/nerf/fox/images/0110.jpg, source_sha256: af0dcd1b517aa0501a97cd2fb626366dfd8fc8b7580c04c4c7bd13c129116a4c, sha256: d5b4316fb09bc0a2b79bd324b2ed955ad6d42f27741651246e7c2f37e866518f}
  kitchen:
    source: facebookresearch/vggsfm
    folder: examples/kitchen/images/
    what: a kitchen counter with objects, indoors, all around
    selection: all
    images:
    - {file: 00.jpg, path: examples/kitchen/images/00.png, source_sha256: 8d1df20fe03e8d6bd10969eb3a7fb0b8436d9ef56107efc260c5ad569c50cc90, sha256: 775e7df1788314bdb47264107bb5a76714ada669ad41157d98a8eed0c3f74ed3}
    - {file: 01.jpg, path: examples/kitchen/images/01.png, source_sha256: 0eaf36e01f1bc2038dfceea2436daf6e2a92975e0da04719ad5572f288851950, sha256: b297c45334a8aeee73a1a4e062e9d4b240b93ff213da7c49ddbe75c229b41d67}
    - {file: 02.jpg, path: examples/kitchen/images/02.png, source_sha256: a31e34c478b2e60dea340ade67c4002cdb04dfff0dd517ae707ca8fe92b68d54, sha256: c7ab301435656d900a5cda096e15c0ef4436b8a7337b18aa8c5e7b9dbc264238}
    - {file: 03.jpg, path: examples/kitchen/images/03.png, source_sha256: 60e52cf7ddcca4babd5607936d56f83527b94218f1ed8fac8857c7538f0650c3, sha256: 4a5291a480fc7ed7c7c8bd96aee8a976119bb7c2b37d46cf95fa15faaeb78aff}
    - {file: 04.jpg, path: examples/kitchen/images/04.png, source_sha256: 3acab183fc9f735a4350e82b8bbd314a9144b83081bb18a2033d2c17b3dbef7a, sha256: 7ddaa7c214dece49c277927b958829bc4193cfff549e3ac0c005df84cc9770ab}
    - {file: 05.jpg, path: examples/kitchen/images/05.png, source_sha256: ffe9bcefed31ac1ae3c051058bbd6d0ae028ab1857e08977fb0d4117570b9685, sha256: 71d62b397cdbe0ab5fcb76b3015c09d517d94daf7f58b237625b7e30261bd208}
    - {file: 06.jpg, path: examples/kitchen/images/06.png, source_sha256: 6cc65a05b5f7f8a2792aa146469bd9fe1a662194e32731c95767d676b3dd8cab, sha256: 4feb40433240b4acfa0cd72765a94f39622e76f311114976b14711d1ffff92d1}
    - {file: 07.jpg, path: examples/kitchen/images/07.png, source_sha256: 0bf97ccb0b1a4738667aff8711f081cfac31da7c56b0be4eff547531816fe893, sha256: e3d9410024c15081d654a4f245c4c19306200544e6a0d12ce1d17e85931a24c3}
    - {file: 08.jpg, path: examples/kitchen/images/08.png, source_sha256: 6401c6d9fd0b9f8b65b36ca84ef23ad873fc90a1a5fe71aca66db0e7681c3d9c, sha256: 61947c2ac1370ff91d49a0304a3fc24bc4397787219032f0aed3571a06fec17c}
    - {file: 09.jpg, path: examples/kitchen/images/09.png, source_sha256: 0a82da8b3eddacf233afe59d98ba82cfe0609d90d7bffc4a65a4ba926ff1282e, sha256: b689658838b3a8d9006ec7dc849b961abf8c01ea41c7969b3f0a461d42df8859}
    - {file: 10.jpg, path: examples/kitchen/images/10.png, source_sha256: 96801094366db71370c8efa08c203dcd14686c154d8d6300f417fcefba82288f, sha256: 5081a94f9c796af68904368c5c9f47a7679bcd35a70ed73ebc1c05cea10fc678}
    - {file: 11.jpg, path: examples/kitchen/images/11.png, source_sha256: af6080131a28b8561afc34c9f0301392c8702c1aca596e6b56c97175dc9859cb, sha256: de9484e2dbf4e0974a8ab7962ba2900e8ab050e5128120ec20853493550c438c}
    - {file: 12.jpg, path: examples/kitchen/images/12.png, source_sha256: 343682ed015f0a00687cb6a8d098f34a9e981552ede3222e38eee521129dd5ad, sha256: 90cfa7862df29c0f74c55dfc0dbacbbedf14f6bd17c9be6ea9e2adc4872933df}
    - {file: 13.jpg, path: examples/kitchen/images/13.png, source_sha256: 0e180f03bbc4a7b7517319aa07b888bde1a8c69c0ceeb74ac279fa914b04e300, sha256: a7557bf2ff995673601d0323f332b17a6a1143f64cfacc90d41445ee49f40460}
    - {file: 14.jpg, path: examples/kitchen/images/14.png, source_sha256: 74ce884e515d2ca5f85231e54f750683232931e540143ee56b5910025e3d9b47, sha256: f22b7e3fdedf9aa330a1831e003d099d2567fa0bb67d3b18f2c2e08cbf9c0e5d}
    - {file: 15.jpg, path: examples/kitchen/images/15.png, source_sha256: 99b46e7cd59140890389c5f107ebd1c2629b1f6fc72a7dd5e359fb2cbb0aea0e, sha256: c5259d21aaaf8df8ca35dfab532303a7815677c059e1ac3cf4bc93ce283a9832}
    - {file: 16.jpg, path: examples/kitchen/images/16.png, source_sha256: 9e1525635cd0b776d0308f6fa93f4792b26a1a2d37a3706087bd40b4e22086e7, sha256: 7a6d0113f0d8afdb7f05dd02596e2d4d14f353cd5fef5410e11df275c8e3ea73}
    - {file: 17.jpg, path: examples/kitchen/images/17.png, source_sha256: dbf8bf40f481c5103707df0d4d589b0fc294ac1e97febab7de06e03abdda76fa, sha256: 0a70a7fd2d08a1275b917989df6822da7fee05c946029ee2c324a6e60ac1c822}
    - {file: 18.jpg, path: examples/kitchen/images/18.png, source_sha256: 780c3404b7798d0577021e7231c83d52c3233ed1be6747f6b9c45a647774bfc1, sha256: 42098faead6fd51559c18962ea1591c71e2e96ba9c75eb1a9a945bd677d6b752}
    - {file: 19.jpg, path: examples/kitchen/images/19.png, source_sha256: 01e4ec1e8fcc041f34218f964aad86fad54b915f66b9de43c3c7910a9c3ab39d, sha256: 8304e657264defb8e5ad1876ebb8be12c6361473349f425936bdef4323d99365}
    - {file: 20.jpg, path: examples/kitchen/images/20.png, source_sha256: 12323468e8c7b800587de7fe015d10fc0a6bbee036ca81d110455fcd493fde17, sha256: 3293416be4dc32281b625a281265e7783689a41997ed61350602f0dd87300503}
    - {file: 21.jpg, path: examples/kitchen/images/21.png, source_sha256: 2cc5e2fb8515cd0019e916b6df46d5a00ba394aa2eaaa189f68a84eb43e2fc71, sha256: 00491e06006d7ee568260106b36b74c970e2e82e9274f0b0780e1dca66db2136}
    - {file: 22.jpg, path: examples/kitchen/images/22.png, source_sha256: 5ba9e57bba6bb6fc3e0e9262ecd51ff1af28c0bc84a21450640e9e936e376919, sha256: a523e06489941e2da63977dd69705ce742f44fac34297851240df3a1fccd2fae}
    - {file: 23.jpg, path: examples/kitchen/images/23.png, source_sha256: 3a11e6d9eb8bde839fd7784454924b1f024a9ac77e1c2a1c43369acffb81f932, sha256: bd3137920274526455d565acd60034c634ac55164bfa418d83cfeb9fdc11b46d}
    - {file: 24.jpg, path: examples/kitchen/images/24.png, source_sha256: ad1a98cee6eaddb71cacbd5428abdac2c467418a6ab92a0ec6f31a7f9b81bb82, sha256: f44ce33a113d99310b5f4d7597bbf5aedfeb42cbafc5ba0fb4a91f83e27e81a6}
  statue:
    source: facebookresearch/vggsfm
    folder: examples/statue/images/
    what: a statue, outdoors
    selection: all
    images:
    - {file: 000.jpg, path: examples/statue/images/000.jpg, source_sha256: aca81ede79384e90bbe057a951b71fbb9bc709a3191bb2bb54a05019029360af, sha256: d70584d7e7c7ab53e5d52afd580cf2c3d3a096b93b9d0c6362b497ff374c62ff}
    - {file: 002.jpg, path: examples/statue/images/002.jpg, source_sha256: 18fa58af38b7c31420e818700a58428e599f2950e3e4b119071ebb975ab04a13, sha256: 31be7a782255a1237040054c4643bb379e2f2d7f597d36cc7563b9c5b632d26a}
    - {file: 004.jpg, path: examples/statue/images/004.jpg, source_sha256: 5108b2de57cf17898d0ed31c5e42d5a084232de15cc6124d01143534f27fa9e3, sha256: 4118af34dbfe616acfdf317dec700cdb69185963a77a9267c422753e886b3b09}
    - {file: 006.jpg, path: examples/statue/images/006.jpg, source_sha256: 976c7d34efbd942d23e3ccea1ffdd213c09388a6986e6f65854c515c40aeeae7, sha256: 06a62725b4044a7743a8d2fe4e674bc48c0ef210ce4cd54df3e5c0b38aea162e}
    - {file: 008.jpg, path: examples/statue/images/008.jpg, source_sha256: 891202fc06db30afa824988a6974f40d4495bb87981f9bee861a09ea42c6b3f7, sha256: d56a72fe0588eabee2edcbfc335f88817cef771e864895ec67cb48debecc2a90}
    - {file: 010.jpg, path: examples/statue/images/010.jpg, source_sha256: 89266e9752da89b6969c5ef8ddfd64a2adc389d4ae0db90bafb2478efe5d87bc, sha256: d1bf24e6f31bf49620f5359e1edec0cd4ccffdab1ffc61673c6b392260cd0ec8}
    - {file: 012.jpg, path: examples/statue/images/012.jpg, source_sha256: 3a1a5512af7bb65cd45b925be615d64c7d52b4bfa1e5bd48e9ee199729a148ca, sha256: ebed962d2d88c1d79f5706e581464fdd0b34c6b67efceb3c4bf5372ff5625bf5}
    - {file: 014.jpg, path: examples/statue/images/014.jpg, source_sha256: f4840c70fea2bf2663d766a2ddfb57ec12bf8dc0a5cf2797573be9dffc710a0a, sha256: 5537b0c45eccec052ee4419bc35753a7d672b9d698bb1f2ee9a7ec9dd471de3f}
    - {file: 016.jpg, path: examples/statue/images/016.jpg, source_sha256: af8e4265f7d1a1d3adbdd9831b921e7363fc3447d267dd169d7d7b6e000f7160, sha256: 0ba576850dd2b072d17e109016b0dc86d2b4bee2d1a051c361ed5e5c677c2a8b}
  cake:
    source: facebookresearch/vggsfm
    folder: examples/cake/images/
    what: a cake on a table, indoors, low resolution
    selection: all
    images:
    - {file: frame000020.jpg, path: examples/cake/images/frame000020.jpg, source_sha256: 78e72404f2b0fd05ec71345f9ed743fe330dde11ca987f64e271486d943f17da, sha256: a75d7a30f11fb51482581a8c330e42ff05b7fcf8f052b972da6ec50bd2b3e2e8}
    - {file: frame000069.jpg, path: examples/cake/images/frame000069.jpg, source_sha256: d4efe1f63bb7ef8bfadfd9afe1e165ca4018506f3dbf4845466546b44e7e2b4f, sha256: 42ba898d18f9a338eb0de703cf697262072fdec17180a5eca6f1a56089bc0fa3}
    - {file: frame000096.jpg, path: examples/cake/images/frame000096.jpg, source_sha256: 7e63f8a9d714892146a7e0bc066d0075db22e1ac425e943f0abdd7caf2f880e5, sha256: 61b55764fcf26583436b8b39986845cec14f4cee55ac1674a40b83b85f044482}
    - {file: frame000112.jpg, path: examples/cake/images/frame000112.jpg, source_sha256: b9a57189ee3bbe6b52349592533457e77138ebb7fed056fd73247b90460cff18, sha256: e345d088c30ae5d6f73f1d5be65c94c9198b831757635a04c70ee6669542fc79}
    - {file: frame000146.jpg, path: examples/cake/images/frame000146.jpg, source_sha256: 563f5cc71d4188f3e7c09f5bd6d561a533835a00c5188df44838adf36296d946, sha256: c9d0be682322cf615e3416807d71b2aa142c04f95512baf5577d18d2473c35b3}
    - {file: frame000149.jpg, path: examples/cake/images/frame000149.jpg, source_sha256: a20caee5a91f5b3781ace9f06da2553d119868c407328f1e838317bc63c9f6a1, sha256: 2a06f361ae40f2803e6eed246a38745899b917e0cdc2151c81af13ac62ba163d}
    - {file: frame000166.jpg, path: examples/cake/images/frame000166.jpg, source_sha256: b49e5a3b3273af43732c7e628ebabe85ea6e3bbf0208365d091108a84a0b4235, sha256: 6983c8da84075e42f4df70240247808f40450dbb761f0109b42b6e3379c0065b}
    - {file: frame000169.jpg, path: examples/cake/images/frame000169.jpg, source_sha256: 02cbe57392b4dc48e71373727de5b9ca39e7bf44694af4fa575579aef3539499, sha256: 012385c0fab7f33b669c7d7070218cb2a5f5dfeb86b40736e9e1839d9458af12}
  apple:
    source: facebookresearch/PoseDiffusion
    folder: pose_diffusion/samples/apple/
    what: an apple on the ground, all around (CO3D)
    selection: all
    images:
    - {file: frame000007.jpg, path: pose_diffusion/samples/apple/frame000007.jpg, source_sha256: 5f2b98f082cb1f8bf0bc8dd369a58952e4b2808bbf1cd2ee0c09b2397728d71d, sha256: 3a93f2c30fdbac930e359c76c3f8352fc88eecf3295c5b583c39a14bc7c7e5e6}
    - {file: frame000012.jpg, path: pose_diffusion/samples/apple/frame000012.jpg, source_sha256: 0a4a8676909a4a500598e3e15ea34ef5d8598c740f20926be97a949bb61ce100, sha256: 9e05e48fac8c7b16987d01c6e716c01cacb115f887c57e56c335f3d2e4fcabf4}
    - {file: frame000017.jpg, path: pose_diffusion/samples/apple/frame000017.jpg, source_sha256: 8ccabf884f69494922110a42e1a4bff9c982f7f62dcb4a3a22071dc86f161537, sha256: 80deee1fdb197fe4822cddb746b95072d4ae98005551281ae4e7a88877b0f80a}
    - {file: frame000019.jpg, path: pose_diffusion/samples/apple/frame000019.jpg, source_sha256: dbf51e6b5a99044a9bf4de693b8eeaf192552f2dc17f925aca6eb21583c631e0, sha256: 21f626dd87645b1aa742e1b34f5a5ea8d1df733c459d25e38ac200e0d1e75b97}
    - {file: frame000024.jpg, path: pose_diffusion/samples/apple/frame000024.jpg, source_sha256: 7aa0a2192fb1a67f4a29179017e907a943f4bc14ad877c11dd8a1154fd8787e4, sha256: 71b45d2529545ec0462a16112458780d311e7cab5d9414c3350077b0332a3dff}
    - {file: frame000025.jpg, path: pose_diffusion/samples/apple/frame000025.jpg, source_sha256: 4161d9e11f546c18d07384730ab7123644b1114d53212c65da47166db7740847, sha256: 6a4838d14bace8ec34ecf3591a61404342c406269bdd8be5b4ce44222c484419}
    - {file: frame000043.jpg, path: pose_diffusion/samples/apple/frame000043.jpg, source_sha256: 882fdaa84ae1284cc53ace1c0e3dfdc4b8e36ee77c7512fbb55c36a1b251dfde, sha256: dbb112ba5c10d42878c6f0d90437cb8fe84e463e4b3f0d94eda722f8ad677677}
    - {file: frame000052.jpg, path: pose_diffusion/samples/apple/frame000052.jpg, source_sha256: e3718350e9fdc4097e16196bec72be7d9ad0a94553f06f3b283dedc2a8599d26, sha256: 92dfaeaae8b6978ce2068f9f1e028048dd3c8b178061fc348976759e850ea726}
    - {file: frame000070.jpg, path: pose_diffusion/samples/apple/frame000070.jpg, source_sha256: 1817432d64a517c553eca53e833bf25558fcdcba8a1b4ab77b928ba1011b087e, sha256: d25f91894865237084711af7c51ad43e466d432801c03947099a825647b35cc7}
    - {file: frame000077.jpg, path: pose_diffusion/samples/apple/frame000077.jpg, source_sha256: dce94a0d417787a9896584f1b4e6cb41b8ff7464285422b45cd215e97c478f00, sha256: 0ace594341e16707f40d6ed42a5bf1495c5ffad5fa323b091785d2c9be6f1a98}
    - {file: frame000085.jpg, path: pose_diffusion/samples/apple/frame000085.jpg, source_sha256: 75583ead8c1852a88c93e6a7d9fe6319c0ee46702ec6ff3d5bfe63fe0c3b65f9, sha256: c305c8d52682f5914b6eb4942e87d69069a1a8a19746fa6fd366f832c432b364}
    - {file: frame000096.jpg, path: pose_diffusion/samples/apple/frame000096.jpg, source_sha256: 879091f3afc72bfd8f0ac5bddfd5c8136a0d59117e7688493d4e5baee8b55bc6, sha256: fa6889dda64f091a000482f690b276f09a91295f499ad6d175279d6a94d6a02c}
    - {file: frame000128.jpg, path: pose_diffusion/samples/apple/frame000128.jpg, source_sha256: e6bbfd2858f84a9b232557e1e903eed3dd8d299cd7ef06ea4a685c742bf5f7c4, sha256: 0c6a9c1ddb9ba38dc433c76698c36b218914e855ee5429413f4eb39f23a8baec}
    - {file: frame000145.jpg, path: pose_diffusion/samples/apple/frame000145.jpg, source_sha256: 53ad8f3248bac4103984c2d93ab4ea9c00919851295bdefe23fadb90a9d46855, sha256: 6f5dfec7839a71eed063b7e5b4fd38d5863728edccdd6bd284bddd666c132437}
    - {file: frame000160.jpg, path: pose_diffusion/samples/apple/frame000160.jpg, source_sha256: 050be97aa97940eea88521a84c8e10d600ff76c16bcf4ab12d8e8e6f71a2b8e3, sha256: 04ba40b3a2a1847599a46c4e35c9891e68ad2c137839893475f98d30842e8529}
    - {file: frame000162.jpg, path: pose_diffusion/samples/apple/frame000162.jpg, source_sha256: bf3136b61f22e8cbba55f8aacf25740e95a0da5273c1dd2a5486e238e757a1bc, sha256: 52e5d7a1076e28afd5b651b8df47cc6b394e45fcc1665038693e538a86ad1daa}
    - {file: frame000168.jpg, path: pose_diffusion/samples/apple/frame000168.jpg, source_sha256: 9d0e38d98a61af2453a4925e68be209349e23c5ec10a1873195b967e5e37951d, sha256: 1b2aea15540e234b517d7df51f7f07319c52af02027a523979865cc08b28ecc3}
    - {file: frame000172.jpg, path: pose_diffusion/samples/apple/frame000172.jpg, source_sha256: f38f6d8af5fc88d17445fd9e099a19cf91b36d512215b661cd948d2d1f63d034, sha256: 2a6aec7b3c1d8b0cd18f954c4b365f988c978e0928c171994697aa4fac5e678b}
    - {file: frame000191.jpg, path: pose_diffusion/samples/apple/frame000191.jpg, source_sha256: faea79bb2af880f6bad8c1d9518b62c0872d8a91651148d9659e6ddcb8990acc, sha256: 4035e1d3e6de2846b9a63114a01158538b9fdb0f6885822829f8c182c27fcba3}
    - {file: frame000200.jpg, path: pose_diffusion/samples/apple/frame000200.jpg, source_sha256: 705c57364d5c3b336a9e22deb83e743a73746522f75f484070496e1685d00acc, sha256: 251521b596e6dc27d49f6309dd147648d9f8bca15d188c4c4d162bdae1057458}
  freiburg:
    source: magicleap/SuperGluePretrainedNetwork
    folder: assets/freiburg_sequence/
    what: an office desk, handheld RGB-D camera sequence
    selection: all
    images:
    - {file: 1341847980.722988.jpg, path: assets/freiburg_sequence/1341847980.722988.png, source_sha256: a84f24b35cfa73f3180d63a6f6068cbae637ff5c3612c8ef05882ce3979607cc, sha256: 2994d5923bf5553c9f19c1926bce056760210491f179525d1553cd9a45047631}
    - {file: 1341847981.726650.jpg, path: assets/freiburg_sequence/1341847981.726650.png, source_sha256: 412444ac5b49e20c7645aa73971fd726c6b850aa5cddd26e5cc3c98be2fca9b5, sha256: 13558637fead43b70480e47083d6c8523dcffbb114e165cd2a9aa375f959e801}
    - {file: 1341847982.730674.jpg, path: assets/freiburg_sequence/1341847982.730674.png, source_sha256: 7503ce561dc0ed56f6729987d6ea0b20d0dbbaaab4bf94a0c5da0af8acfad6b8, sha256: db602cb5b58c4878d4cab8793f0674f18d4afbb5aeb06a6f6e3d3a992ec8fb7b}
    - {file: 1341847983.738736.jpg, path: assets/freiburg_sequence/1341847983.738736.png, source_sha256: d17f1787d5ebaa8bec78d11dc7ca495b13c4bcf90a2107535e1ca1dfa350d97a, sha256: 90c1413af32a479908fe19773bd75dbcf430f70a9e2a4c4c097502691db88174}
    - {file: 1341847984.743352.jpg, path: assets/freiburg_sequence/1341847984.743352.png, source_sha256: a55c645df3d230382c221d4d369d6fcd4a584e4c2de121fefd4f3f95de3b25ea, sha256: 0bc215d439f5a67b89a4591d9bbb07b93eeedb32cfdb12d45e102eb04450bea8}
    - {file: 1341847985.746954.jpg, path: assets/freiburg_sequence/1341847985.746954.png, source_sha256: 48d6756acce2e4017f3e00617e5160c0fd78bf0eadc21d597810b01604690f86, sha256: e4eebd711afc20dde2a862f2da28f063fdcbd971cc8b66a2f137d9296864ca0a}
    - {file: 1341847986.762616.jpg, path: assets/freiburg_sequence/1341847986.762616.png, source_sha256: b90f0e5e645c314b1cb1990a061bb92022fdc9af6552de434ce4cf1db40a6eee, sha256: b9a4f2fdef4fcda28af2cc3e88379adde173bbfc30ed0e58b5ef676457c800db}
    - {file: 1341847987.758741.jpg, path: assets/freiburg_sequence/1341847987.758741.png, source_sha256: 4e00ba6b00d5ef3784acd99c9fedb1ad2bee4567f9b29e538986a5f85979b1f6, sha256: 0b7338904eac5aadeb2ffb719de3e03bf2d51f32be9c3f1ffec712eef386266f}
    - {file: 1341847988.769740.jpg, path: assets/freiburg_sequence/1341847988.769740.png, source_sha256: f35067b7544f444e24905bc193c5eed61327bea5992c9e014c0189a3f6520727, sha256: 596d55017aac491d50ea4010baf2cb60cf80b60e82dc3be8fda806960ce6b16a}
    - {file: 1341847989.802890.jpg, path: assets/freiburg_sequence/1341847989.802890.png, source_sha256: cf192251b2fe065c7be629371d3188a4d56b98ae0f2ea0ab2c875957d507a9f0, sha256: 33019c1d56e2013613c4d3a56856fba6e1a4531a17ad4735ca8e2b449c0facf8}
    - {file: 1341847990.810771.jpg, path: assets/freiburg_sequence/1341847990.810771.png, source_sha256: 19f4363e745cd112293ec7b4a2e5dea1559057162f6f261759c332109d83dbdb, sha256: 8f56273f413e33a26a63d52ecb312ccfac8f0a5a9c2d40db2b4f16b5fb388f72}
    - {file: 1341847991.814748.jpg, path: assets/freiburg_sequence/1341847991.814748.png, source_sha256: f81aa446d60920c0b6ac37f516e63b2c7ed0e1183e21a9cb188d0a05be72b4ab, sha256: 1379b3f0dfe76e64d06a55fce8c9eb243c7efce4df16f0c757800b99942ff425}
    - {file: 1341847992.818723.jpg, path: assets/freiburg_sequence/1341847992.818723.png, source_sha256: 7511b531d44390668f0690583ea84a697f75eb38e0f7ea8f3932f11856248dc3, sha256: ed6277e86bb21e3fe9cd5f6fc453be1cdf85942f911d5caad0c0a37389a4867a}
    - {file: 1341847993.826735.jpg, path: assets/freiburg_sequence/1341847993.826735.png, source_sha256: 8e2f6de9d16c2cd4cf36d3762049097ae7b5c1d76c392909289ced927143d6cf, sha256: f735224e8473ddde188db7e946a802f399a9998f7b1aa0d1359bdf3ec109e3e5}
    - {file: 1341847994.866828.jpg, path: assets/freiburg_sequence/1341847994.866828.png, source_sha256: 70dfd81a1e9e9b2584dd722ef35666c29e12f1f55f982ef2d8a8a768188f6217, sha256: dbd637eaeedc424c2f5a2347c90c7ab4ad9f29cfec7031f968f98330f55cde95}
    - {file: 1341847995.870641.jpg, path: assets/freiburg_sequence/1341847995.870641.png, source_sha256: 9f2fb83a292accc505fdecae554c4abd2b811e0f8658efc5e9389bc77765c4a1, sha256: 7402ef838bdbc7a3e5075c725e00f8bc32f44223129585115e236e5875d1214f}
    - {file: 1341847996.874766.jpg, path: assets/freiburg_sequence/1341847996.874766.png, source_sha256: 7017e5ac9c1795179a10360cfbe3642203bda3df47ef4989064197dd4ffd2421, sha256: 174f9d4f060c350b88fce2f9e4679852435a62e37b9b09df8d52b10a4baec09d}
  nle_tower:
    source: naver/mast3r
    folder: assets/NLE_tower/
    what: a tower, outdoors, phone photos
    selection: all
    images:
    - {file: 01D90321-69C8-439F-B0B0-E87E7634741C-83120-000041DAE419D7AE.jpg, path: assets/NLE_tower/01D90321-69C8-439F-B0B0-E87E7634741C-83120-000041DAE419D7AE.jpg, source_sha256: 09facfdf35aa2f047104108d5c72a2a280df5621c22630774629d8ad1000ab22,
      sha256: ca9a6b8f9dff534db87f51cdaca59f2170b14642339e5a555923e6b265f024d1}
    - {file: 1AD85EF5-B651-4291-A5C0-7BDB7D966384-83120-000041DADF639E09.jpg, path: assets/NLE_tower/1AD85EF5-B651-4291-A5C0-7BDB7D966384-83120-000041DADF639E09.jpg, source_sha256: 757ce3334fe5384fe5ea894ae57517c5c5c0fff70dca035b5e32986945d37658,
      sha256: 034bfd8703adb871035e53220eb2b84db35edb67d04230078b17cfc702d11dd5}
    - {file: 2679C386-1DC0-4443-81B5-93D7EDE4AB37-83120-000041DADB2EA917.jpg, path: assets/NLE_tower/2679C386-1DC0-4443-81B5-93D7EDE4AB37-83120-000041DADB2EA917.jpg, source_sha256: cbb0484bdd923843030acbf9c4e7f0b54b22ede657ce9f11afeb413bb680c417,
      sha256: dd927da4e7098238014128560f554a5d3666eb2a8eed63d038dbf22177c8c062}
    - {file: 28EDBB63-B9F9-42FB-AC86-4852A33ED71B-83120-000041DAF22407A1.jpg, path: assets/NLE_tower/28EDBB63-B9F9-42FB-AC86-4852A33ED71B-83120-000041DAF22407A1.jpg, source_sha256: e0615b731161063e5fdcbbc8ed5fba30ec27bb0866bba2d364285ecc2c331037,
      sha256: fca5eb1d9591825afce801ecc65b794fca19dbd3f61edd0ee4e53106f3bd7ba3}
    - {file: 91E9B685-7A7D-42D7-B933-23A800EE4129-83120-000041DAE12C8176.jpg, path: assets/NLE_tower/91E9B685-7A7D-42D7-B933-23A800EE4129-83120-000041DAE12C8176.jpg, source_sha256: 3df9a79b7256f7cb51f713af1115a2ea04a32963ad697eb741cb0b916b6ae706,
      sha256: 89a586a43ab76528bda968ac201b5879b2c536730ae27696e00f663c25c7e398}
    - {file: CDBBD885-54C3-4EB4-9181-226059A60EE0-83120-000041DAE0C3D612.jpg, path: assets/NLE_tower/CDBBD885-54C3-4EB4-9181-226059A60EE0-83120-000041DAE0C3D612.jpg, source_sha256: 3d41a16810a3b59389dd7d8291341a3bdf037a8cc8a9d9a7ac75694517a0bd5c,
      sha256: ba78b6464b0c3c978ea7e987e910f7b7c79f79a8e40192e741e0d5de1520d866}
    - {file: FF5599FD-768B-431A-AB83-BDA5FB44CB9D-83120-000041DADDE35483.jpg, path: assets/NLE_tower/FF5599FD-768B-431A-AB83-BDA5FB44CB9D-83120-000041DADDE35483.jpg, source_sha256: c060178a3e35c3bdfe92003e45c2e450e7a24932e4c46ddf12cc221b64c90159,
      sha256: 160c4a9bfb2e36744d294655a12212a4512bfe83309b702d3a580d9c7e644eec}
  skull:
    source: KarmenKei/HiimelOyunUhaan
    folder: bd2/photogrammetry_backend/jobs/skull01/images/
    what: a skull, camera moving around it, flash
    selection: every2
    images:
    - {file: 01.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/01.JPG, source_sha256: 49cc69b7e2e8999252c71536cc5a8a0ee32ae25d56d896969542653fa93e4858, sha256: 3762fc96a06f04a7ef785228995f810d2d39787adc93aabce241b81220cbc034}
    - {file: 03.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/03.JPG, source_sha256: 3aae3bbf830469ea8711915545627692b9655de9f881fa0b9a128543b8fb4be1, sha256: b5f8286fce88dd4819be46dd360afaa942157a68f6266828f38aa42fd937fa69}
    - {file: 05.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/05.JPG, source_sha256: 762c2fe0f5780bc57ae7c3e65bafc5046c60756b65428576aa47d54df03e994c, sha256: 570ee6d864842a04615ce51e9dfbe234e0e9e97da20dc1751ed0fbf9f82c75ba}
    - {file: 07.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/07.JPG, source_sha256: cef6c51017e11d2c35f359f80920a28d866c6bc7d1d4f6e876e1718a328ec79c, sha256: 32a86574eeb98f72998bb33779e57f3e5513aeb2581b6992399d8f1c3b2b6211}
    - {file: 09.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/09.JPG, source_sha256: 6190f02734af4cd137426afba19352d2c3b412e4016ec844eae61c882e341eb4, sha256: 13a55afdd11668024e8b222b546f5f5d8f9ae1949371ef4ee7f507e8dd9daf2a}
    - {file: 11.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/11.JPG, source_sha256: dcec8cd3c1036abc0e2e9a1231c207367098bedbddcc39c25d3777861547db6c, sha256: 0188b540f1a9c6992014364c467d87a5df329132543fecba07541ba9de902941}
    - {file: 13.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/13.JPG, source_sha256: 06074dbb72eaf56786bfcb9d69da66aa47657f076090d9e470ba2e5c19169700, sha256: 63be4559fa5ec3cdab2698592c844555ff425bd5fd2913cb36c7acdf21b00ded}
    - {file: 15.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/15.JPG, source_sha256: 3366c2efb3f7b70114b94792b9c6b85141b4631111f8bb0f447d370ca0fb098f, sha256: d540a1752fcea750789ab16f954c0fa9eab9751d8643605b462fb03b721d2aba}
    - {file: 17.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/17.JPG, source_sha256: 2a477f0850b834c03b62f935763a76ff4ea70ab43280651d70f70ad6478be1c0, sha256: c7cf8dab1b23a167ca00eb9062213edd1e086911b4860c3c6e25ea3efe7df043}
    - {file: 19.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/19.JPG, source_sha256: f2ec5465e8122f5090b8cff8d4b826538a46ec5f92a7bb896ff996dc6330b38f, sha256: cf95c9412d91b25d53370f079224bcedeec7f882b90cf90925c132c3203a0de6}
    - {file: 21.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/21.JPG, source_sha256: 4340e1cf8a235d56f2f20bc13e88c7d6454a5da505d22afa7b8660744875008c, sha256: 153cff57ad251aeae8ded39d392c5570b3bc13d5b780bc33f72d13615218e8a4}
    - {file: 23.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/23.JPG, source_sha256: 65bad3c165456eb4a3fbda728d96a3f0029d9b1f93f78b38fa3bf9423d731145, sha256: 7684ba7cc3c5de60b335a01fb237dd2bbe8ba6347ebefd351ac252da947eb190}
    - {file: 25.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/25.JPG, source_sha256: b5c0bc007b3fb2e5f69a9ee1e82cb48cc2ac75c68ee01acef6681bbc3b52d9dc, sha256: 34869b4c2f93fcb1f913caec8b3e0acc8e9fd8cb5a7dab24954bc2eed1313f52}
    - {file: 27.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/27.JPG, source_sha256: 4b4966c3bb6a3b4ab2ced285c93db332f5eb07f5e3c2e58ffc62a1e430e561c8, sha256: 6befe977929c909d228dc5be309c3b68816e54070fd1eebc544517c7add106be}
    - {file: 29.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/29.JPG, source_sha256: 246e892d23dbaf7f3c2435e590cdb5dcdacaafea90e1d9241d503d98bde7d90a, sha256: 8d3f03364a090bb22d24816aef3031e691fcf9fa483ddd9cd1fca5c00261541a}
    - {file: 31.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/31.JPG, source_sha256: f5b2a210a50ce36d015c30011ffa990aabe0ff8674f614c012d5773882056a5a, sha256: 1b583f399a3bd15be8f05ed2381fbf1a550c1f31bb7a7d39261429043a5da35f}
    - {file: 33.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/33.JPG, source_sha256: 64acd461e65259e30466f334aa971c8172b0eda4f0ed0d5e7c02ae33f48643ba, sha256: 4d4596583c8cf6e9fd6c293ed8f1f972c17258269c1ba94e80296944f1118e38}
    - {file: 35.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/35.JPG, source_sha256: 9a47a124923456410b888e173826b1ade8d9962f0d0f450405e7b62e4e7d29d2, sha256: 6c95f21f61d46cba82be4651206db611e4fcf9b611f896425fbd2482dddefa1f}
    - {file: 37.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/37.JPG, source_sha256: 94e7a40958d78162f69d88d25efcad38a26fbab23185ce11ec34fba6e0a9428f, sha256: d2e7b571934fa81db4e698a5d7c8954f77d6822cd913d4d5bc5ac4bcdbe0ac46}
    - {file: 39.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/39.JPG, source_sha256: 4998b689efc7d21f9915eb21cf9fb8a7173772e1f9f6de788dc144ed7936212d, sha256: 79ec186295a5e164704a70ffa14d2d2426d3ec00fea0298a99cb0891ec05bd6a}
    - {file: 41.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/41.JPG, source_sha256: 2a036eada33dd9d51d33a86ca5a4d79827fdee88680d0a6b8021cf7ff07b36d9, sha256: d809f5dda51baeccd85a48a70ba0ac1febbb8e0ca2113cc80570dc52c52ab501}
    - {file: 43.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/43.JPG, source_sha256: b68a1b30c40ba5cf33aeb4b9f9e88aca976035bdb68f0a583749b535ea18ee1b, sha256: cb84cf1bbafb03f436b7df9f8f9a9bcbf4f3bad33f2e96a7cfe48de05b8c477f}
    - {file: 45.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/45.JPG, source_sha256: 06480d0f09f9883c5775ec05e9b5b1bd06c844bd5d0e5f881c7cec9a534dca0b, sha256: d7dc4e20a1486338aeda90a54d9de98215a99a2099ecdd10cadd3fa7ccc31626}
    - {file: 47.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/47.JPG, source_sha256: e7e31e16c37c12ab3fd5861fd11b1fe14146483421096030656f222bc5cc8e63, sha256: 2db511667d2584bf638c43ebd8f0e139659a4ab2bb5587db4d7e4f4fe05361b2}
    - {file: 49.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/49.JPG, source_sha256: a5998ce3427fed73ef77a958dc114332991e982b8197ab49d01b5523136db04f, sha256: 0b88fc2be72124c46847950d0ab4810b1e26b369def9527667593457713a73f7}
    - {file: 51.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/51.JPG, source_sha256: d55902935c8bb0585a73d5a824467110f3b17120b89441d231a4d6cde97fa452, sha256: c638e2c111f035655c31ce4224b0fe8fecb75816024d71e1e4ddae2c51b7b04a}
    - {file: 53.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/53.JPG, source_sha256: 9d0226f4a980728f2763b180da0780d24284ea3af4935bbaf31c43560e6b5da6, sha256: 08af3496000d585791bd1c572c730224a13ffb83093c6fa1abebbe4261a65e1a}
    - {file: 55.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/55.JPG, source_sha256: 4fbb55876ff33f2cb8dd1ffd1e3f7163adbeb7b8736f779965cbaa2118d648a1, sha256: f74cd1592f9694f2dbf69f6cfe9e27db52ecee9b3a331e2da0eb4e60d836fa48}
    - {file: 57.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/57.JPG, source_sha256: 6377cb5bf0202754a9401b2108fbb9b79a25c3444a13de50618acc8b5655469d, sha256: b96b76e3be566cd1cdf569f36285dcddb1c8d92489577ce719dbdf4cd3f26d73}
    - {file: 59.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/59.JPG, source_sha256: ab46179ba690c6c12213cb1c267282fcb52c42c62cbbf167031478b2b21e4fa5, sha256: bdadbdfd12eae7103989afb9e120f4bbe1c5850f8c0ba0561ff854741f43eeb2}
    - {file: 61.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/61.JPG, source_sha256: 95b42548ca3300432b7be3e8c9769eb2a1103170d28fda8cf282acc9588dc52d, sha256: b3738212184b8c3157a61200f9da58f5a6b01ad3fb53bbc16ec5da5d8c86c9ab}
    - {file: 63.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/63.JPG, source_sha256: 3a2e0699dfe0059c43b143cdb8f60d7180d2038f156d5a2a8a01bdce6f9e22f9, sha256: a4ce1c2e50798cb6e5ab07101ec49156f7905f99e7bfe786cb372eddfaa462ca}
    - {file: 65.jpg, path: bd2/photogrammetry_backend/jobs/skull01/images/65.JPG, source_sha256: 37d10ebb65c7c69ead8412bdccb8dfc291944cf6e9c3bca6a467ea5f762800c7, sha256: 35fd8c17137492326aab6c1928893ec3f07290dfd866d075744a02e9aa256264}
